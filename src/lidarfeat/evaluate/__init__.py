"""Evaluation of feature detectors: repeatability on real logs, truth on simulation.

One module per family of figures:

- :mod:`.repeatability`: repeatability of features between scans with known
  poses, its chance level, and the re-detection error;
- :mod:`.revisit`: the same over revisits, scans of different passes whose
  poses lie close together;
- :mod:`.truth`: precision, recall, position error and NEES against the
  exact truth of simulated scans;
- :mod:`.trajectory`: ATE, RPE and pose NEES of an estimated trajectory;
- :mod:`.agreement`: how many of one detector's features another finds;
- :mod:`.run`: runs and times detectors over a log and gathers the figures;
- :mod:`.report`: the JSON file, the terminal table and the plots.

Examples
--------
>>> import numpy as np
>>> from lidarfeat import simulate
>>> from lidarfeat.baselines import LineCornerDetector
>>> scans = [simulate.square_room_scan(position=(0.05 * i, 0.0)) for i in range(3)]
>>> evaluate_detector(LineCornerDetector(), scans, gaps=(1,))["repeatability"]["1"]["0.1"]
1.0
"""

from .agreement import agreement
from .repeatability import (Repeatability, chance, predicted_visible, random_points,
                            relative_pose, repeatability)
from .revisit import revisit, revisit_chance, revisit_pairs
from .run import (evaluate_detector, evaluate_features, evaluate_log, reference_poses,
                  run_detector)
from .trajectory import (align, apply_transform, ate, ate_positions, interpolate, pose_nees,
                         rpe)
from .truth import demo_scenes, evaluate_truth, truth_scores

__all__ = ["Repeatability", "agreement", "align", "apply_transform", "ate", "ate_positions",
           "chance", "demo_scenes", "evaluate_detector", "evaluate_features", "evaluate_log",
           "evaluate_truth", "interpolate", "pose_nees", "predicted_visible", "random_points",
           "reference_poses", "relative_pose", "repeatability", "revisit", "revisit_chance",
           "revisit_pairs", "rpe", "run_detector", "truth_scores"]
