"""Software-in-the-loop kinematic fixed-wing vehicle and threat emitter speaking MAVLink."""
