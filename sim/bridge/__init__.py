"""perimeter-sim as the physics of someone else's firmware: ``perimeter-sim --physics-for ...`` (docs/firmware-physics.md).

The firmware (ArduPilot SITL with ``--model JSON``, PX4 SITL with ``simulator_mavlink``) flies; perimeter-sim
supplies what its own physics would: the plant (the native quadrotor or JSBSim through the rotor seam, the
rover's unicycle) driven by the firmware's motor outputs, and the sensors made from the plant's state. The
runner drives the clock: each lockstep advance it sends the physics process becomes exactly that much
firmware time.

- :mod:`~sim.bridge.firmware_params`: the firmware's parameter files read (the ESC constants the plant
  shares with the firmware come from the same file the firmware loads);
- :mod:`~sim.bridge.esc`: motor outputs -> plant commands (PWM or normalised controls -> rotor speeds;
  wheel throttles -> speed and turn rate);
- :mod:`~sim.bridge.plants`: the plants the firmware drives (a quadrotor at the rotor seam, a rover);
- :mod:`~sim.bridge.sensors`: specific force, magnetic field, barometer, noise;
- :mod:`~sim.bridge.ardupilot_json`, :mod:`~sim.bridge.px4_hil`: the two firmware interfaces;
- :mod:`~sim.bridge.clock_link`: the runner's lockstep link (perimeter-sim's advance protocol);
- :mod:`~sim.bridge.server`: the process (one loop, no threads); :mod:`~sim.bridge.cli`: its command line;
  :mod:`~sim.bridge.errors`: the firmware lost.
"""
