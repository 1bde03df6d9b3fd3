"""Winch force controllers of J-3 (feedforward, predictive, model-correcting), their
estimators, the safety supervisor and the CANopen CiA 402 drive bridge."""
