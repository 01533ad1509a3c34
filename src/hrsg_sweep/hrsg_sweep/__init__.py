"""Monte-Carlo campaigns (``hrsg sweep``) and historian back-fills (``hrsg backfill``) on Dask."""
