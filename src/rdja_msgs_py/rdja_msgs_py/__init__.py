"""The rdja topic contract in code: topic and joint names, QoS profiles, message/array conversions and
the rosbags typestore used for bags.  Modules: :mod:`.names`, :mod:`.qos`, :mod:`.conversions`,
:mod:`.typestore`.
"""
