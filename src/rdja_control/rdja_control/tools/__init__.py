"""Command-line tools: design, arm analysis, validation, the stack launcher and the demo."""
