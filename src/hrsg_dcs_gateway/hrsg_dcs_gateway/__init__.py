"""OPC UA gateway to a DCS (docs/dcs.md)."""
