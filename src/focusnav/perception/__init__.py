"""Perception pretraining data: frames of the student's sensors with privileged labels.

``dataset`` is the on-disk format (shards, manifest, reader; pure numpy/torch);
``capture`` places the robot kinematically in a student env and captures one frame
per env (simulator layer).
"""
