"""Reports a clinician reads (HTML with inline SVG) and the exports an engineer loads."""
