"""TensorDict modules: the skill VAE (encoder, decoder), the real NVP skill prior, the single-step
behaviour prior, state normalisation.

Skill-window keys (batch ``[B]``): :data:`STATES` ``[H, S]`` and :data:`ACTIONS` ``[H, A]`` in;
:data:`Z_LOC`, :data:`Z_SCALE`, :data:`Z` ``[Z]`` and :data:`DECODED_ACTIONS` ``[H, A]`` out.
"""

from reskill_rl.modules.behaviour_prior import BehaviourPrior, load_behaviour_prior, save_behaviour_prior
from reskill_rl.modules.flows import ConditionalRealNVP, PriorInverse
from reskill_rl.modules.normalization import StateNormalizer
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
    "save_behaviour_prior",
    "save_skill_model",
]
