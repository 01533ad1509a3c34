"""Historian CSV replay source: :class:`CsvSource` and :func:`open_csv_source` (ROS-free)."""
from __future__ import annotations

from pathlib import Path

from hrsg_bags.provenance import data_label
from hrsg_core.signals import SOURCE_DCS_LOG
from hrsg_historian.dcs_csv import read_dcs_csv
from hrsg_historian.dcs_tags import REQUIRED_SIGNALS, DcsTagMap, load_tag_map
from hrsg_replay.sources import RecordedSource, SampleKeeper


class CsvSource(RecordedSource):
    """A historian export resampled by :func:`hrsg_historian.dcs_csv.read_dcs_csv` (period ``dt_s``,
    default the tag map's).

    ``report``: the reader's :class:`~hrsg_historian.dcs_report.DcsLogReport`. Samples the reader
    marks invalid are skipped with the signals that were missing. ``synthetic``: the file's
    leading ``#`` comment says SYNTHETIC (as bags/dcs_sample/ does); otherwise plant data.
    """

    kind = "csv"
    source_code = SOURCE_DCS_LOG

    def __init__(self, path: str | Path, tag_map: DcsTagMap | None = None, *,
                 dt_s: float | None = None, method: str | None = None,
                 max_samples: int | None = None,
                 validation_file: str | Path | None = None) -> None:
        self.path = Path(path)
        tmap = tag_map if tag_map is not None else load_tag_map()
        self.tag_map = tmap
        self.result = read_dcs_csv(self.path, tmap, dt_s=dt_s, method=method)
        self.report = self.result.report
        keeper = SampleKeeper(self.source_code, max_samples, validation_file)
        for k, meas in enumerate(self.result.measurements):
            if keeper.full:
                break
            if not self.result.valid[k]:
                missing = [s for s in REQUIRED_SIGNALS if not self.result.signal_valid[s][k]]
                keeper.skip(k, meas.t_s, "missing signals", ", ".join(missing))
                continue
            keeper.offer(meas)
        self.synthetic = _says_synthetic(self.path)
        self.description = (f"DCS export {self.path.name}"
                            + (f" — {data_label(True)}" if self.synthetic
                               else f" ({data_label(False)})"))
        dt = (self.result.measurements[0].dt_s if self.result.measurements
              else dt_s if dt_s is not None else tmap.dt_s)
        super().__init__(keeper.kept, keeper.skipped, dt, None)

    @property
    def t0_epoch_s(self) -> float | None:
        """Epoch time of t_s = 0 (the export's first kept timestamp)."""
        return self.report.t0_epoch_s


def _says_synthetic(path: Path, max_lines: int = 20) -> bool:
    try:
        with path.open(encoding="utf-8-sig", errors="replace") as fh:
            for _ in range(max_lines):
                line = fh.readline()
                if not line:
                    break
                if not line.lstrip().startswith("#"):
                    break
                if "synthetic" in line.lower():
                    return True
    except OSError:
        return False
    return False


def open_csv_source(path: str | Path, *, tags: str | Path | None = None,
                    dt_s: float | None = None, max_samples: int | None = None,
                    validation_file: str | Path | None = None) -> CsvSource:
    """A :class:`CsvSource` over ``path``: ``tags`` the tag map file (default
    config/dcs_tags.yaml), ``dt_s`` the resample period (default the tag map's). Raises
    ConfigError for a bad tag map."""
    return CsvSource(Path(path), load_tag_map(tags) if tags is not None else None, dt_s=dt_s,
                     max_samples=max_samples, validation_file=validation_file)
