"""Analysis of jumps: recorded bags and campaigns of many jumps (ROS-free).

* :mod:`~terrain_jump.analysis.frames`: ``apex_from_frames(bag, image_topic,
  metres_per_pixel=..., zero_height_row=...)`` -> ``FrameReport``: the white-ball
  tracker and the apex fit over a bag of camera frames only (recorded here or elsewhere);
* :mod:`~terrain_jump.analysis.jump_report`: ``report_jump_bag(bag)`` -> ``JumpReport``: a
  suite jump bag's apex re-detected from ``/rod_track`` beside the recorded ``/apex``
  and the plan;
* :mod:`~terrain_jump.analysis.campaign`: a campaign as data (:class:`CampaignSpec`,
  its :class:`Job` s with stable ids), the :class:`JumpRunner` protocol and the
  in-process :class:`FastRunner`, the resumable journal, serial / local-process /
  Dask execution with identical results, per-group statistics and the summary files
  and figures (:func:`run_campaign`, :func:`summarise`, :func:`write_outputs`).

* :mod:`~terrain_jump.analysis.calibration`: ``calibrate(jumps, params, names)`` ->
  ``CalibrationResult``: terrain or drive parameters fitted by least squares to the
  apexes of recorded jump bags (``load_calibration_jump``, ``find_bags``), with
  standard errors and residuals, written as a new terrain profile (``write_profile``).

The campaign's ROS runner (the real pipeline) lives in ``terrain_jump.ros``. Errors:
:class:`~terrain_jump.analysis.campaign.CampaignError`,
:class:`~terrain_jump.analysis.calibration.CalibrationError`.
"""

from terrain_jump.analysis.calibration import (
    CalibrationError,
    CalibrationJump,
    CalibrationResult,
    calibrate,
    load_calibration_jump,
)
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
    "CalibrationError",
    "CalibrationJump",
    "CalibrationResult",
    "CampaignError",
    "CampaignResult",
    "CampaignSpec",
    "FastRunner",
    "Job",
    "JumpRecord",
    "JumpRunner",
    "calibrate",
    "execute_jobs",
    "load_calibration_jump",
    "run_campaign",
    "summarise",
    "write_outputs",
]
