"""Monte-Carlo studies that combine simulation and identification (the recovery benchmark).
"""
