"""The mechanics below the segment: rotations, rigid bodies, coupling, solver, point elements."""
