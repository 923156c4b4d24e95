<?xml version="1.0"?>
<!--
  perimeter-mav: the planet the JSBSim backend flies on. A non-rotating sphere of the WGS84 semimajor
  radius whose GM gives exactly the native model's g = 9.80665 m/s^2 at sea level
  (GM = g R^2 = 9.80665 * 6378137^2 = 3.989407e14 m^3/s^2 = 1.4088458e16 ft^3/s^2),
  with standard (spherical) gravity: no
  Coriolis or centrifugal terms, so hover thrust is m g on both backends.
-->
<planet name="perimeter-flat">
  <semimajor_axis unit="M">6378137.0</semimajor_axis>
  <semiminor_axis unit="M">6378137.0</semiminor_axis>
  <rotation_rate unit="RAD/SEC">0.0</rotation_rate>
  <GM unit="FT3/SEC2">1.4088458419742e16</GM>
  <J2>0.0</J2>
</planet>
