"""Plant identification from DCS historian exports (``hrsg identify``), ROS-free."""
