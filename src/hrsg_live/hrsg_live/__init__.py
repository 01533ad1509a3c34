"""hrsg_live (layer 4): the live view of a running graph over the Foxglove WebSocket protocol.

Modules: :mod:`~hrsg_live.address` (``--live [HOST:]PORT``), :mod:`~hrsg_live.derive` (the
derived channels, a plain core), :mod:`~hrsg_live.bridge` (the foxglove-sdk server, its
channels and the bounded hand-over queue; no rclpy), :mod:`~hrsg_live.node` (the managed
lifecycle node that subscribes to every topic), :mod:`~hrsg_live.view` (``hrsg view``: a bag
served the same way) with :mod:`~hrsg_live.playback` (its pause / seek / speed, a plain core).
Read-only: no client publishing, no service calls, no parameter writes. docs/live.md.
"""
