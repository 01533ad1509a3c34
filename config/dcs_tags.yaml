# DCS historian CSV export -> PlantMeasurement signals (hrsg_historian.dcs_tags, hrsg_historian.dcs_csv).
#
# The tag names below are those of OUR synthetic sample export
# (bags/dcs_sample/pareh_sar_export_synthetic.csv); they are plausible ISA-style names, not the
# Pareh-sar plant's real tag list. For a real export, copy this file and map its columns.
#
# tags: <column name as in the CSV header, without the "[unit]" part>:
#   signal: x1_c | d1..d7 | u_cmd_kg_s | valve_pos_kg_s | setpoint_c | x2_c | aux:<name> (reference only)
#   unit:   optional if the header carries it ("TI-501 [degF]"); if both are given they must agree
#           temperatures degC, degF, K; flows kg/s, t/h, kg/h, lb/h, klb/h; pressure bar, kPa,
#           MPa, psi, Pa; "%" of valve range (u_cmd_kg_s, valve_pos_kg_s: -> kg/s via
#           valve.u_max_kg_s of plant.yaml); d6 degC/s, K/s, degF/s; d3 K*kg/s
#   scale, offset: engineering value = raw * scale + offset, in `unit` (default 1, 0)
#   range:  [lo, hi] in OUR unit of the signal (degC, kg/s, ...); outside -> bad value
# Required signals: x1_c, d1..d7, u_cmd_kg_s (d6 is derived from d4 when it is not a tag;
# d3 may come from `constants`). valve_pos_kg_s is optional; so is setpoint_c, the outlet setpoint
# in force (degC; the controller follows it, without it --setpoint-c or the scenario); so is x2_c,
# the attemperator-outlet (desuperheater outlet) temperature transmitter where the plant has one
# (degC; resampled like the process values; without it x2_c is NaN and the observer estimates x2).
# Our sample export has no x2 column; a site with that transmitter adds e.g.
#   TT-502:
#     signal: x2_c
#     unit: degC
#     description: attemperator outlet steam temperature
#     range: [100.0, 650.0]
timestamp:
  column: Timestamp
  format: auto            # auto: ISO 8601 / "YYYY-mm-dd HH:MM:SS[.fff]" / epoch seconds; or a strptime format
  utc_offset_h: 3.5       # naive timestamps are local time (Iran Standard Time, UTC+03:30)
resample:
  dt_s: 1.0               # sample period, s, within hrsg_core.config.SAMPLE_PERIOD_RANGE_S
  method: linear          # linear | hold (sample-and-hold)
  max_gap_s: 10.0         # raw samples further apart than this: the samples between are invalid
  d6_window_s: 10.0       # d6 = causal least-squares slope of d4 over this window
  u_cmd_shift_samples: 1  # sample k carries the command of t_{k-1} (docs/CONTRACTS.md)
limits:
  max_samples: 2000000    # refuse exports whose time span would give more samples (bad timestamps)
tags:
  TI-501:
    signal: x1_c
    description: final superheater outlet steam temperature
    range: [300.0, 650.0]
  FI-101:
    signal: d1
    unit: t/h
    description: GT fuel flow
    range: [0.0, 100.0]
  FI-201:
    signal: d2
    description: desuperheater inlet steam flow
    range: [0.0, 200.0]
  TI-401:
    signal: d4
    description: desuperheater inlet steam temperature
    range: [200.0, 650.0]
  TI-402:
    signal: d5
    description: spray water temperature
    range: [20.0, 350.0]
  FI-202:
    signal: d7
    description: desuperheater outlet steam flow
    range: [0.0, 200.0]
  FC-601.OUT:
    signal: u_cmd_kg_s
    unit: "%"
    description: spray valve controller output (command), % of valve range
    range: [0.0, 8.0]
  ZI-601:
    signal: valve_pos_kg_s
    unit: "%"
    description: spray valve position feedback, % of valve range
    range: [0.0, 8.0]
  PI-301:
    signal: aux:p_hp_bar
    description: HP drum pressure (reference only)
constants:
  d3: 0.0                 # metal heat-storage term: no tag in the export; 0 = metal in equilibrium
quality_markers: ["Bad", "Bad Input", "Bad Quality", "I/O Timeout", "IO Timeout", "#N/A", "N/A",
                  "NaN", "null", "Comm Fail", "No Data", "Shutdown", "Calc Failed", "Scan Off",
                  "Pt Created", "Over Range", "Under Range", "Configure", "Out of Serv", "---", "?"]
