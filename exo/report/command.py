"""The old home of `cosim report`'s registration (exo.report_command), for installs whose entry-point metadata still
names `exo.report.command:register`; a fresh `pip install -e .` names exo.report_command, which loads faster."""
from exo.report_command import register, run_report  # noqa: F401
