"""Offline tools, never run on the vehicle: route evaluation, the planner comparison and its
flight harnesses, plots. They import the core (physics, planning, scenario); nothing in the
core imports them."""
