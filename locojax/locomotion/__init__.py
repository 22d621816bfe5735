"""Walking synthesis: paths, the locomotion model, and its evaluation.

Conventions: metres and seconds, y up, ground plane (x, z); a path is a ``(time, 3)``
array of pelvis positions at the frame rate; heading 0 walks along +z and positive
angles turn left (see `locojax.locomotion._paths`).
"""

from . import chains as chains
from ._metrics import DEFAULT_HEIGHT_THRESHOLD as DEFAULT_HEIGHT_THRESHOLD
from ._metrics import DEFAULT_SPEED_THRESHOLD as DEFAULT_SPEED_THRESHOLD
from ._metrics import FootContacts as FootContacts
from ._metrics import GaitStatistics as GaitStatistics
from ._metrics import cadence_over_time as cadence_over_time
from ._metrics import distances_to_path as distances_to_path
from ._metrics import foot_contacts as foot_contacts
from ._metrics import foot_skate as foot_skate
from ._metrics import gait_statistics as gait_statistics
from ._metrics import path_error as path_error
from ._metrics import straight_tilt as straight_tilt
from ._limits import MAX_SYNTHESIS_FRAMES as MAX_SYNTHESIS_FRAMES
from ._limits import check_synthesis_size as check_synthesis_size
from ._paths import DEFAULT_CUTOFF_HZ as DEFAULT_CUTOFF_HZ
from ._paths import STRIDE_BAND_HZ as STRIDE_BAND_HZ
from ._paths import Arc as Arc
from ._paths import Bezier as Bezier
from ._paths import Line as Line
from ._paths import PathSpecError as PathSpecError
from ._paths import Polyline as Polyline
from ._paths import arc_path as arc_path
from ._paths import bezier_path as bezier_path
from ._paths import heading_from_path as heading_from_path
from ._paths import line_path as line_path
from ._paths import parse_path_spec as parse_path_spec
from ._paths import path_from_segments as path_from_segments
from ._paths import path_from_spec as path_from_spec
from ._paths import path_length as path_length
from ._paths import path_to_heading_frame as path_to_heading_frame
from ._paths import polyline_path as polyline_path
from ._paths import real_path_from_motion as real_path_from_motion
from ._paths import split_path as split_path

from ._evaluate import EvaluationResult as EvaluationResult
from ._evaluate import TrialEvaluation as TrialEvaluation
from ._evaluate import chain_vaf as chain_vaf
from ._evaluate import evaluate as evaluate
from ._identify import TrialSignals as TrialSignals
from ._identify import identify_locomotion as identify_locomotion
from ._identify import trial_signals as trial_signals
from ._features import MAX_LATERAL_ACCELERATION as MAX_LATERAL_ACCELERATION
from ._features import path_features as path_features
from ._features import ps_input as ps_input
from ._features import ps_target as ps_target
from ._model import LocomotionModel as LocomotionModel
from ._model import Upright as Upright
from ._upright import make_upright as make_upright
from ._upright import model_straight_tilt as model_straight_tilt
from ._block import Block as Block
from ._paths import gait_phase as gait_phase
from ._paths import phase_features as phase_features
from ._preset import CHAIN_NAMES as CHAIN_NAMES
from ._preset import DEFAULT_PRESET as DEFAULT_PRESET
from ._preset import PRESETS as PRESETS
from ._preset import Preset as Preset
from ._pretrained import load_pretrained as load_pretrained
from ._synthesis import chain_cascade as chain_cascade
from ._synthesis import euler_orders as euler_orders
from ._synthesis import synthesize as synthesize
from ._batch import OUTPUT_KINDS as OUTPUT_KINDS
from ._batch import BatchSynthesis as BatchSynthesis
from ._batch import distributed_shard as distributed_shard
from ._batch import synthesize_batch as synthesize_batch
from ._footplant import FootplantOptions as FootplantOptions
from ._footplant import Footplants as Footplants
from ._footplant import clean_chain_rotations as clean_chain_rotations
from ._footplant import clean_footplants as clean_footplants
from ._footplant import detect_contacts as detect_contacts
from ._footplant import footplant_cleanup as footplant_cleanup
from ._footplant import footplant_cleanup_batch as footplant_cleanup_batch
from ._footplant import leg_joints as leg_joints
from ._footplant import two_bone_ik as two_bone_ik
