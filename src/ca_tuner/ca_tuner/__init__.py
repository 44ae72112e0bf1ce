"""Cultural algorithm tuner, metrics and cost functions, bag scoring and replay, offline and
online tuning of the IT2-FLC.
"""
