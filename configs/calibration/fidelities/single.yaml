# One fidelity: the target's scene as configured (+scene=..., with the measurement's conditions), cost 1.
full: {scene: {}, cost: 1.0}
