"""Stand-alone SITL-style simulated vehicles (quadrotor, ground rover) speaking MAVLink over UDP."""
