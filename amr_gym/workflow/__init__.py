"""The paper's workflow: identify (Sec. III), design (Sec. IV), calibrate the simulator to
the identified model, reproduce the experiments (Sec. V) and write the reports.

- :mod:`~amr_gym.workflow.identification`: closed-loop ARMAX identification of ``G_ol``;
- :mod:`~amr_gym.workflow.design`: root loci, margins, the lead design;
- :mod:`~amr_gym.workflow.calibration`: the kinematic plant fitted to ``G_ol(jw)``;
- :mod:`~amr_gym.workflow.calibration_report`: ``results/calibration.md``;
- :mod:`~amr_gym.workflow.dynamic_calibration` and :mod:`~amr_gym.workflow.dynamic_report`:
  the dynamic plant against ``G_ol``, ``results/dynamic/README.md``
  (:mod:`~amr_gym.workflow.dynamic_slip`: its laps with a slippery patch);
- :mod:`~amr_gym.workflow.experiments`: the competition lap and the reference step;
- :mod:`~amr_gym.workflow.paper_figures` (figures) and
  :mod:`~amr_gym.workflow.paper_report` (the reproduction table): ``results/paper/``.

May import: every layer below the CLI (:mod:`amr_gym.utils` included) except
:mod:`amr_gym.train` and :mod:`amr_gym.classroom` (it runs the baselines through
:mod:`amr_gym.bench`).
"""
