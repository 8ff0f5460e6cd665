"""Command-line tools of puma_osc: model inspection, bringup, recording, analysis, bounds."""
