"""Evaluation: the ``sitcom-eval`` CLI (:mod:`.cli`), episodes serially or on Ray (:mod:`.runner`),
the table of methods (:mod:`.methods`), and tables, plots and videos (:mod:`.report`).

Nothing heavy is imported here; ``python -m sitcom_gym.eval --help`` lists every option.
"""
