"""
Your first skills
=================

Hello.
"""
print("hi")
