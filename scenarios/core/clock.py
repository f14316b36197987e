"""The one clock: the physics rate and the control rate, defined once.

The world steps at ``PHYSICS_HZ`` (the original pipeline's CARLA synchronous mode, 30 Hz);
drivers that decide (the expert, a trained model) and the recorder work at ``CONTROL_HZ``
(10 Hz), every ``TICKS_PER_CONTROL`` physics ticks. Human devices are read every physics
tick. Every other rate in the code derives from these (docs/original-pipeline.md, "Rates").
"""

PHYSICS_HZ = 30  # world ticks per second
CONTROL_HZ = 10  # decisions and recorded frames per second
PHYSICS_DT = 1.0 / PHYSICS_HZ  # s
CONTROL_DT = 1.0 / CONTROL_HZ  # s
TICKS_PER_CONTROL = PHYSICS_HZ // CONTROL_HZ  # 3
FRAME_MS = 1000.0 / PHYSICS_HZ  # one physics tick in ms (a human device's frame)

assert PHYSICS_HZ % CONTROL_HZ == 0, "the control rate must divide the physics rate"
