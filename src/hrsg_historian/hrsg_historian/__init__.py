"""hrsg_historian: DCS historian CSV exports, ROS-free.

:mod:`~hrsg_historian.dcs_tags` (the tag map), :mod:`~hrsg_historian.dcs_csv` (the reader;
``python -m hrsg_historian.dcs_csv FILE`` prints its report), :mod:`~hrsg_historian.dcs_report`.
"""
