"""sitcom_gym.policies"""
