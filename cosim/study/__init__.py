"""The paper's study: scenarios, in-process loops, designs, metrics, figures, the
reproduction report and sweeps. Uses the master and the built FMUs; the master knows
nothing of it."""
