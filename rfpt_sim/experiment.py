def main(args=None):
    print("placeholder")
