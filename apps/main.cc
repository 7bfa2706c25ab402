// kinetrace — command line entry point.
#include <iostream>

int main() {
  std::cout << "kinetrace " << KT_VERSION << "\n";
  return 0;
}
