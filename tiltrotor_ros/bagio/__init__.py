"""Bag I/O: the CDR wire format (wire), MCAP bags (bag) and a run's recording (recording)."""
