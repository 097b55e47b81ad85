"""Stage 4, the derivation: a plant's dynamics in (either path), the programs of every
controller variant out: the registry of algorithms and modes, the symbols and layout
contract, the computed-torque law and q_mr, the adaptations and the acceleration sources."""
