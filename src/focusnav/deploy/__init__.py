"""Deployment: ONNX export of the student's inference path."""
