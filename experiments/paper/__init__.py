"""The paper's figures and tables: one config each (``configs/``), the runner that
trains and reports them (``reproduce``), and per-window means of a run (``summarize``)."""
