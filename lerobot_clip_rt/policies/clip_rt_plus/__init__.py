"""CLIP-RT+ (``--policy.type=clip_rt_plus``): CLIP-RT's backbone plus a parallel action-chunk decoder."""
