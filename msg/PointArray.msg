BetterPoints[] points
