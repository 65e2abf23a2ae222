# The notes' recommended gust injection gain k_w = 1 1/s (default: 0.3 1/s; see docs/paper-decisions.md).
plant:
  ros__parameters:
    wind:
      gain: 1.0
