# Rigid ground: the particle board laid over the bed (paper, section IV-A).
terrain:
  name: rigid
  model: rigid
  description: Rigid ground (particle board); the foot stands still until the ground load reaches 0.
  # Planner phases: foot fixed on the ground, then flight to the CoM apex (paper Fig. 4a).
  phase_schedule: [stance, flight]
