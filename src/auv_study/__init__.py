"""The paper's study on top of the engine: metrics, the claims of Section 5, the
comparison runs and figures, the HTML report, and the subcommands they add to
``python -m cosim`` (:mod:`auv_study.plugin`, registered as an entry point)."""
