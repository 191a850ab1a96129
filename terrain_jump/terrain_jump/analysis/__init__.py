"""Analysis: campaigns of many jumps and their statistics (ROS-free).

* :mod:`~terrain_jump.analysis.campaign`: a campaign as data (:class:`CampaignSpec`,
  its :class:`Job` s with stable ids), the :class:`JumpRunner` protocol and the
  in-process :class:`FastRunner`, the resumable journal, serial / local-process /
  Dask execution with identical results, per-group statistics and the summary files
  and figures (:func:`run_campaign`, :func:`summarise`, :func:`write_outputs`).

Still to come (the observer issue): reports of recorded jumps from bags, and
calibration of terrain and drive parameters from them. Errors:
:class:`~terrain_jump.analysis.campaign.CampaignError`.
"""

from terrain_jump.analysis.campaign import (
    CampaignError,
    CampaignResult,
    CampaignSpec,
    FastRunner,
    Job,
    JumpRecord,
    JumpRunner,
    execute_jobs,
    run_campaign,
    summarise,
    write_outputs,
)

__all__ = [
    "CampaignError",
    "CampaignResult",
    "CampaignSpec",
    "FastRunner",
    "Job",
    "JumpRecord",
    "JumpRunner",
    "execute_jobs",
    "run_campaign",
    "summarise",
    "write_outputs",
]
