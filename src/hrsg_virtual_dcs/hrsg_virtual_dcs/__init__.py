"""Virtual DCS for tests and demos; all its data are synthetic (docs/dcs.md)."""
