"""The CiA 402 CAN motor driver node over python-can, the simulated drives and plant physics it can
host, and bag record/play.
"""
