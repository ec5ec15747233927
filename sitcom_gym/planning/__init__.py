"""sitcom_gym.planning"""
