"""``stickslip tune``: an engine's settings and dt searched for the cost/accuracy trade-off
on one scenario (`study`), and what a person reads of it (`outputs`): every trial, the
front, one sensitivity figure per setting, and the settings file of the best trial."""
