"""sitcom_gym.eval"""
