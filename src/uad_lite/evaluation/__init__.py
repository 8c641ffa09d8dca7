"""Evaluation on the benchmarks: dataset adapters, protocols, baselines, a resumable runner and reports.

    uad-lite eval --dataset mask:PATH --report runs/dev
    uad-lite eval --dataset agd20k:PATH/AGD20K/Unseen --protocol uad --report runs/agd-unseen

Layout: :mod:`.datasets` reads the benchmarks into :class:`~.datasets.Item` rows, :mod:`.protocols` says
how an item is shown to a method and scored, :mod:`.baselines` holds the model and the baselines it must
beat, :mod:`.runner` evaluates them all item by item (resumable), :mod:`.report` writes the tables and
figures, :mod:`.cli` is the ``eval`` subcommand. The metrics themselves are :mod:`uad_lite.metrics`.
"""
