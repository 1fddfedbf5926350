"""The console faces, one module per command: argparse, then one library call.

=================  ==========================  =========================================================
command            module                      library call
=================  ==========================  =========================================================
``ogmp-train``     :mod:`ogmp.cli.train`       :func:`ogmp.train.train`
``ogmp-eval``      :mod:`ogmp.cli.eval`        :func:`ogmp.train.evaluate` (``--curve``: every checkpoint)
``ogmp-epsilon``   :mod:`ogmp.cli.epsilon`     :func:`ogmp.analysis.estimate_epsilon` / rollout ε̂
``ogmp-rho-sweep`` :mod:`ogmp.cli.rho_sweep`   :func:`ogmp.analysis.rho.run_sweep`
``ogmp-encoder``   :mod:`ogmp.cli.encoder`     :func:`ogmp.encoder.report.run_encoder_study`
``ogmp-lineage``   :mod:`ogmp.cli.lineage`     :func:`ogmp.train.train` per stage, then
                                               :func:`ogmp.train.choose.score_checkpoint` per checkpoint
=================  ==========================  =========================================================
"""

from ogmp.cli.eval import main as eval_main
from ogmp.cli.rho_sweep import main as rho_sweep_main
from ogmp.cli.train import main as train_main

__all__ = ["eval_main", "rho_sweep_main", "train_main"]
