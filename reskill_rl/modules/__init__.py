"""TensorDict modules: the skill VAE (encoder, decoder), the real NVP skill prior, the single-step
behaviour prior, state normalisation.

Skill-window keys (batch ``[B]``): :data:`STATES` ``[H, S]`` and :data:`ACTIONS` ``[H, A]`` in;
:data:`Z_LOC`, :data:`Z_SCALE`, :data:`Z` ``[Z]`` and :data:`DECODED_ACTIONS` ``[H, A]`` out. The prior's
modules read ``z`` or ``g`` ``[Z]`` and ``state`` ``[S]`` (:mod:`reskill_rl.keys`). The decoder and the normaliser
also have numpy forms for per-step loops (``numpy_kernel()``, :mod:`reskill_rl.modules.numpy_kernels`).
"""

from reskill_rl.modules.behaviour_prior import BehaviourPrior, load_behaviour_prior, save_behaviour_prior
from reskill_rl.modules.flows import (
    ConditionalRealNVP,
    PriorForward,
    PriorInverse,
    prior_forward_module,
    prior_inverse_module,
)
from reskill_rl.modules.normalization import NumpyNormalizer, StateNormalizer
from reskill_rl.modules.skill_model import (
    SkillCheckpointError,
    SkillModel,
    check_state_size,
    load_skill_model,
    save_skill_model,
)
from reskill_rl.modules.skill_vae import (
    ACTION_BOUND,
    ACTIONS,
    DECODED_ACTIONS,
    STATES,
    Z_LOC,
    Z_SCALE,
    NumpyDecoder,
    SkillDecoder,
    SkillEncoder,
    Z,
    decoder_module,
    encoder_module,
)

__all__ = [
    "ACTION_BOUND",
    "ACTIONS",
    "DECODED_ACTIONS",
    "STATES",
    "Z",
    "Z_LOC",
    "Z_SCALE",
    "BehaviourPrior",
    "ConditionalRealNVP",
    "NumpyDecoder",
    "NumpyNormalizer",
    "PriorForward",
    "PriorInverse",
    "SkillCheckpointError",
    "SkillDecoder",
    "SkillEncoder",
    "SkillModel",
    "StateNormalizer",
    "check_state_size",
    "decoder_module",
    "encoder_module",
    "load_behaviour_prior",
    "load_skill_model",
    "prior_forward_module",
    "prior_inverse_module",
    "save_behaviour_prior",
    "save_skill_model",
]
