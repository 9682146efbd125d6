"""The paper's models as pure numpy functions: no I/O, no clock.

One module per family of equations (sections II-III of the paper):

- :mod:`.kinematics` -- eq. 1-2: motion, slant range, aspect and roll angles, turn radius.
- :mod:`.limits`     -- eq. 3-5: heading-change, pitch and roll limits, checked on a route.
- :mod:`.rcs`        -- eq. 6: ellipsoid RCS; table-driven and constant RCS.
- :mod:`.radar`      -- eq. 7-8: instantaneous and scan-accumulated detection of one radar.
- :mod:`.fusion`     -- eq. 9-12: rank-K fusion of a radar net (exact Poisson-binomial tail).
- :mod:`.detection`  -- the chain eq. 1 -> 6 -> 7 -> 8 -> 12 over many points and radars.
- :mod:`.trajectory` -- the track a fixed-wing flies along a waypoint route (legs and turns).
"""
