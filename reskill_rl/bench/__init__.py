"""``reskill bench``: every stage of the pipeline next to its baseline, measured in one sitting.

One module per stage (:mod:`.envs` for ``env_raw`` and ``env_torchrl``, :mod:`.skill_env`,
:mod:`.collect`, :mod:`.train`, :mod:`.skills_fit`, :mod:`.offpolicy`); each alternates short chunks of the
subject and its baseline (:mod:`.timing`), so that another process on a shared machine slows
both. :func:`run_bench` runs them and :func:`format_table` prints the result.
"""

from reskill_rl.bench.runner import FULL, QUICK, STAGES, Plan, format_table, run_bench

__all__ = ["FULL", "QUICK", "STAGES", "Plan", "format_table", "run_bench"]
