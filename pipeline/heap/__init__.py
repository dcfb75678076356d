"""The depth-averaged heap model: bed fields, model variants, schemes and the time loop."""
