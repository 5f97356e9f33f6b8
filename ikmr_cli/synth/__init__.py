"""The motion synthesiser: seeded SMPL motion in the AMASS layout, the bundled default data.

``dataset`` writes the clips (``synthesize_dataset``; ``ikmr synth``); the generators it layers are
``gait`` (locomotion) with ``legs`` (planted feet, leg IK) and ``com`` (a balanced pelvis path),
``actions`` (reaches, kicks, jumps, random poses), over ``pose`` (the angle vocabulary and joint
ranges). It builds on the human body model (``human``) and nothing above it.
"""
