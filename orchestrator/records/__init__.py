"""Run records: the MCAP log (``mcap_logger``, an observer, and ``logwriter``, its writer process),
reading logs back and recovering a killed run's log (``logs``)."""
